"""REST's compute, below the service: a recording's job parsed and run in worker processes."""
