"""Helpers shared by the tests of several packages: one home, so no helper is copied. Production code
never imports this package. (Some service tests still import the CLI: the arm's scripted expert,
cerebra.cli.arm_expert, and its process launcher, cerebra.cli.procs.)"""
