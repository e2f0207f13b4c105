"""Independent reference models used as checks for the finite-element solver (test-only code)."""
