"""The adversarial sweep of every command (see ``benchmarks/reliability_sweep.py``)."""
