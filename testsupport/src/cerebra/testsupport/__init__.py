"""Helpers shared by the tests of several packages: one home, so no service's tests import the CLI
for a test helper and no helper is copied. Production code never imports this package."""
