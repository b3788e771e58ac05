# The test suites, one fragment per folder of tests/. Each fragment builds
# its programs with host_program (top Makefile) and appends its suites to
# TEST_SUITES, which `make test` runs in this order.
#
#   unit/        cmocka unit tests of the core, plain and under ASan+UBSan
#   plant/       the simulated plant against analytic solutions and invariants
#   sim/         scenarios (cmocka) and fault injection on agv_sim (lock-step)
#   soak/        a simulated day of random commands and faults (make soak; short in make test)
#   dbc/         docs/agv_can.dbc, the protocol's source of truth, against the codec
#   docs/        the docs against the tree: links, paths, function names
#   vcan/        the firmware and agvctl on a real SocketCAN bus (vcan, UML)
#   canopen/     the EDS files, and a CANopen master on vcan against the firmware
#   paper/       the paper reproduction against physics, the doc against the runs
#   speedloop/   the speed loop against its minimum-time bound
#   ident/       motor identification and self-tuning against the plant
#   sweep/       the robustness sweep's options and a short sweep
#   target/      the Cortex-M4F: unit tests and boot under QEMU, instruction budget
#   bench/       host micro-benchmark (make bench; not a test)
#   fuzz/        libFuzzer harnesses with independent oracles, and their regressions
#   static/      cppcheck, gcc -fanalyzer, the MISRA C:2012 baseline

include tests/unit/unit.mk
include tests/plant/plant.mk
include tests/sim/sim.mk
include tests/soak/soak.mk
include tests/dbc/dbc.mk
include tests/docs/docs.mk
include tests/vcan/vcan.mk
include tests/canopen/canopen.mk
include tests/paper/paper.mk
include tests/speedloop/speedloop.mk
include tests/ident/ident.mk
include tests/sweep/sweep.mk
include tests/target/unit/unit.mk
include tests/target/boot/boot.mk
include tests/target/bench/bench.mk
include tests/bench/bench.mk
include tests/fuzz/fuzz.mk
include tests/static/static.mk
