"""The ``sheepdog`` command line: a thin layer over planner/, twin/, service/ and clients/."""
