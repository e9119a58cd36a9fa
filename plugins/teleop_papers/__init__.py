"""The papers' studies side by side with ours: ``teleop reproduce`` (issue 18, item 5)."""
