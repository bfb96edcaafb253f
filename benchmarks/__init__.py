"""On-demand performance benchmarks of the ionet service (not part of the test suite).

python -m benchmarks.stream_load --help
"""
