"""Helpers shared by the tests of several packages: one home, so no service's tests import the CLI
for a test helper and no helper is copied. Production code never imports this package.

- tiers: the test tiers (unit, process, robosuite, torch_model, compose) per path, and the unit-tier guard;
- durations: the duration log every run writes (.test-durations.txt);
- launcher: the last lines of the service processes in a failing test's report, and their cleanup
  (the launcher itself is cerebra.common.procs.ServiceProcess: port 0, ports read back, parent-death signal);
- metrics: the one Prometheus text reader (a missing series is an error, never 0);
- modelcache: tiny models built once and cached by content hash;
- cli: a console script's refusal (exit 2), as a process or in process through its main();
- brain, stack, arena, armguard, floods: real brains, stacks and test worlds for several packages' tests."""
