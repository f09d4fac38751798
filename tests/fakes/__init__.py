"""Test-only stand-ins (never imported by the package itself)."""
