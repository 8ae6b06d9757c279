"""
What is built on the nodes.

The demo, the follower's comparison runs, the fleet's launch plan, the process harness of
the tests and benchmarks. Imports everything below.
"""
