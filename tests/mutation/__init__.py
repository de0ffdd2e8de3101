"""Support for the mutation-testing run (docs/testing.md, tests/MUTANTS.md)."""
