"""Fault injection: small plugins that fail as a user's would, and tests driving real
backends with them."""
