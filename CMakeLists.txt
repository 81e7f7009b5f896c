cmake_minimum_required(VERSION 3.18)
project(titanrl VERSION 0.1.0 LANGUAGES CXX)

option(TITANRL_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TITANRL_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# with ccache (tools/setup installs it) a copied checkout compiles from the original's cache:
# paths below the source tree are hashed relative to it
find_program(TITANRL_CCACHE ccache)
if(TITANRL_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR}
                                  CCACHE_NOHASHDIR=1 ${TITANRL_CCACHE})
endif()
# the libraries also go into the Python extension (a shared object); without semantic
# interposition, -fPIC keeps the inlining of a non-PIC build
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
add_compile_options(-fno-semantic-interposition)

find_package(SUNDIALS REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CLI11 CONFIG QUIET)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(NLopt REQUIRED)
find_package(Torch REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)

function(titanrl_library name)
  add_library(${name} STATIC ${ARGN})
  target_compile_features(${name} PUBLIC cxx_std_17)
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wno-unused-parameter)
endfunction()

# util: errors, files, plots, threads and the MPI world; depends on no other layer
find_package(ZLIB REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)
titanrl_library(titanrl_util src/util/csv.cpp src/util/files.cpp src/util/html.cpp src/util/mpi_world.cpp
                src/util/plot.cpp src/util/zip_archive.cpp)
# spdlog: the log every layer writes to (public: tests/log_guard.cpp watches it)
target_link_libraries(titanrl_util PUBLIC spdlog::spdlog PRIVATE ZLIB::ZLIB MPI::MPI_CXX)
target_compile_definitions(titanrl_util PRIVATE TITANRL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# sim: atmosphere, flight model, integrator
titanrl_library(titanrl_sim src/sim/atmosphere.cpp src/sim/flight_model.cpp src/sim/simulator.cpp
                src/sim/sundials_stepper.cpp src/sim/dispersions.cpp src/sim/stress.cpp
                src/sim/landing_site.cpp)
target_link_libraries(titanrl_sim PUBLIC titanrl_util PRIVATE SUNDIALS::cvodes SUNDIALS::arkode)

# control: level-flight trim, optimal control and re-planning guidance
titanrl_library(titanrl_control src/control/trim.cpp src/control/footprint.cpp src/control/segment_sensitivity.cpp
                src/control/optimal_control_options.cpp src/control/landing_problem.cpp
                src/control/landing_problem_evaluation.cpp src/control/ipopt_driver.cpp
                src/control/slsqp_driver.cpp src/control/optimal_control.cpp src/control/guidance.cpp
                src/control/guidance_estimate.cpp)
target_link_libraries(titanrl_control PUBLIC titanrl_sim PRIVATE NLopt::nlopt PkgConfig::IPOPT
                      SUNDIALS::cvodes SUNDIALS::arkode Eigen3::Eigen)

# rl: the landing environment (the trainer, with libtorch, builds on it)
titanrl_library(titanrl_rl src/rl/lander_env.cpp src/rl/training_options.cpp src/rl/training_curve.cpp)
target_link_libraries(titanrl_rl PUBLIC titanrl_sim)

# rl_torch: networks and DDPG (the only libtorch users)
titanrl_library(titanrl_rl_torch src/rl/networks.cpp src/rl/ddpg.cpp src/rl/trainer.cpp
                src/rl/trainer_checkpoint.cpp src/rl/trainer_demonstrations.cpp
                src/rl/trainer_attempts.cpp src/rl/trainer_labels.cpp src/rl/agent_archive.cpp
                src/rl/trainer_rollouts.cpp
                src/rl/policy_file.cpp)
target_link_libraries(titanrl_rl_torch PUBLIC titanrl_rl "${TORCH_LIBRARIES}"
                      nlohmann_json::nlohmann_json)

# the commit of the source tree, refreshed at every build (generated/git_version.h)
add_custom_target(titanrl_git_version
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${CMAKE_BINARY_DIR}/generated/git_version.h
          -P ${PROJECT_SOURCE_DIR}/cmake/git_version.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/git_version.h)

# eval: evaluation cases, the contenders' flights, metrics, the flight outputs and the report
titanrl_library(titanrl_eval src/eval/cases.cpp src/eval/metrics.cpp src/eval/evaluator.cpp
                src/eval/record_exchange.cpp src/eval/flight_outputs.cpp src/eval/report.cpp
                src/eval/report_sections.cpp src/eval/report_figures.cpp src/eval/figures.cpp)
add_dependencies(titanrl_eval titanrl_git_version)
target_compile_definitions(titanrl_eval PRIVATE TITANRL_VERSION="${PROJECT_VERSION}")
target_include_directories(titanrl_eval PRIVATE ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(titanrl_eval PUBLIC titanrl_control titanrl_rl_torch nlohmann_json::nlohmann_json
                      PRIVATE spdlog::spdlog)

# app: config files, commands, CLI
titanrl_library(titanrl_app src/app/config.cpp src/app/solution_file.cpp src/app/demonstration_library.cpp src/app/commands.cpp
                src/app/atmosphere_command.cpp src/app/flight_commands.cpp src/app/trim_command.cpp
                src/app/optimize_command.cpp src/app/budget_sweep.cpp src/app/footprint.cpp src/app/train_command.cpp
                src/app/train_setup.cpp
                src/app/evaluate_command.cpp
                src/app/learning_commands.cpp src/app/sweep.cpp src/app/sweep_spec.cpp src/app/sweep_report.cpp)
target_compile_definitions(titanrl_app PRIVATE TITANRL_VERSION="${PROJECT_VERSION}")
add_dependencies(titanrl_app titanrl_git_version)
target_include_directories(titanrl_app PRIVATE ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(titanrl_app PUBLIC titanrl_eval titanrl_control titanrl_sim titanrl_rl_torch spdlog::spdlog
                      nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus MPI::MPI_CXX)

add_executable(titanrl src/app/main.cpp)
target_link_libraries(titanrl PRIVATE titanrl_app)

# cmake --install build --prefix DIR: DIR/bin/titanrl finds DIR/share/titanrl/{configs,data,models}
include(GNUInstallDirs)
install(TARGETS titanrl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY configs data models DESTINATION ${CMAKE_INSTALL_DATADIR}/titanrl)
install(FILES README.md BENCHMARKS.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR})

# python: the titanrl module (pybind11) for Debian's interpreter, in build/python/titanrl
option(TITANRL_BUILD_PYTHON "Build the Python module" ON)
if(TITANRL_BUILD_PYTHON AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
  set(PYBIND11_FINDPYTHON ON)
  find_package(Python COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG)
endif()
if(TITANRL_BUILD_PYTHON AND pybind11_FOUND AND Python_FOUND)
  set(TITANRL_PYTHON_DIR ${CMAKE_BINARY_DIR}/python)
  pybind11_add_module(_titanrl src/python/module.cpp)
  target_link_libraries(_titanrl PRIVATE titanrl_app)
  set_target_properties(_titanrl PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${TITANRL_PYTHON_DIR}/titanrl)
  configure_file(python/titanrl/__init__.py ${TITANRL_PYTHON_DIR}/titanrl/__init__.py COPYONLY)
  configure_file(python/pyproject.toml ${TITANRL_PYTHON_DIR}/pyproject.toml @ONLY)
  file(WRITE ${TITANRL_PYTHON_DIR}/titanrl/_paths.py
       "# where the shipped configs, data and models are (written by CMake)\nSOURCE_DIR = \"${PROJECT_SOURCE_DIR}\"\n")
elseif(TITANRL_BUILD_PYTHON)
  message(WARNING "titanrl: no pybind11 or Python development files: the Python module is not built (run tools/setup)")
endif()

if(TITANRL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  function(titanrl_test name source)
    add_executable(${name} ${source} tests/log_guard.cpp)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
    target_compile_definitions(${name} PRIVATE
      TITANRL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" TITANRL_BINARY="$<TARGET_FILE:titanrl>")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
    add_dependencies(${name} titanrl)
  endfunction()
  titanrl_test(log_guard_test tests/util/log_guard_test.cpp titanrl_util)
  titanrl_test(files_test tests/util/files_test.cpp titanrl_util)
  titanrl_test(atmosphere_test tests/sim/atmosphere_test.cpp titanrl_sim)
  titanrl_test(flight_model_test tests/sim/flight_model_test.cpp titanrl_sim)
  titanrl_test(simulator_test tests/sim/simulator_test.cpp titanrl_sim)
  titanrl_test(dispersions_test tests/sim/dispersions_test.cpp titanrl_sim)
  titanrl_test(stress_test tests/sim/stress_test.cpp titanrl_sim)
  titanrl_test(trim_test tests/control/trim_test.cpp titanrl_control)
  titanrl_test(optimal_control_test tests/control/optimal_control_test.cpp titanrl_control)
  titanrl_test(guidance_test tests/control/guidance_test.cpp titanrl_control)
  titanrl_test(evaluation_test tests/eval/evaluation_test.cpp titanrl_eval)
  titanrl_test(optimize_cli_test tests/app/optimize_cli_test.cpp titanrl_app)
  titanrl_test(lander_env_test tests/rl/lander_env_test.cpp titanrl_rl)
  titanrl_test(training_curve_test tests/rl/training_curve_test.cpp titanrl_rl)
  titanrl_test(networks_test tests/rl/networks_test.cpp titanrl_rl_torch)
  titanrl_test(ddpg_test tests/rl/ddpg_test.cpp titanrl_rl_torch)
  titanrl_test(config_test tests/app/config_test.cpp titanrl_app)
  titanrl_test(cli_test tests/app/cli_test.cpp titanrl_app)
  target_compile_definitions(cli_test PRIVATE TITANRL_CMAKE="${CMAKE_COMMAND}" TITANRL_BUILD_DIR="${CMAKE_BINARY_DIR}")
  titanrl_test(train_cli_test tests/app/train_cli_test.cpp titanrl_app)
  titanrl_test(evaluate_cli_test tests/app/evaluate_cli_test.cpp titanrl_app)
  titanrl_test(sweep_test tests/app/sweep_test.cpp titanrl_app)
  if(TARGET _titanrl)
    # the Python module's tests, against the C++ environment's own rollout
    add_executable(env_rollout tests/python/env_rollout.cpp)
    target_link_libraries(env_rollout PRIVATE titanrl_app)
    add_test(NAME python_module COMMAND ${Python_EXECUTABLE} -m unittest -v test_titanrl
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
    set_tests_properties(python_module PROPERTIES TIMEOUT 600 ENVIRONMENT
      "PYTHONPATH=${TITANRL_PYTHON_DIR};TITANRL_BINARY=$<TARGET_FILE:titanrl>;TITANRL_ENV_ROLLOUT=$<TARGET_FILE:env_rollout>;TITANRL_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    # the Python training example at a tiny size: train, export, evaluate
    add_test(NAME python_td3_example
             COMMAND ${Python_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tools/examples/train_td3.py
                     --seconds 3 --envs 4 --cases 2 --out ${CMAKE_BINARY_DIR}/td3_example
                     --binary $<TARGET_FILE:titanrl>
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(python_td3_example PROPERTIES TIMEOUT 300 ENVIRONMENT
      "PYTHONPATH=${TITANRL_PYTHON_DIR}")
  endif()
  # the hostile-input campaign against the built binary (tests/fuzz/fuzz_cli.py: about 850
  # inputs, about six minutes on two cores); Debian's interpreter, as tools/setup installs it
  find_program(TITANRL_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(TITANRL_PYTHON3)
    add_test(NAME fuzz_cli COMMAND ${TITANRL_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_cli.py
             --binary $<TARGET_FILE:titanrl> --source ${PROJECT_SOURCE_DIR})
    set_tests_properties(fuzz_cli PROPERTIES TIMEOUT 900)
  endif()
endif()

if(TITANRL_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(titanrl_bench tests/benchmarks/sim_bench.cpp)
  target_link_libraries(titanrl_bench PRIVATE titanrl_control benchmark::benchmark benchmark::benchmark_main)
  add_executable(titanrl_ddpg_bench tests/benchmarks/ddpg_bench.cpp)
  target_link_libraries(titanrl_ddpg_bench PRIVATE titanrl_rl_torch benchmark::benchmark)
endif()
