#include "app/commands.h"

int main(int argc, char** argv) { return titanrl::RunCli(argc, argv); }
