"""Command-line programs of the core (sma-identify, sma-experiment, ./sma bench)."""
