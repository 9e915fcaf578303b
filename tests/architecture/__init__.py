"""Tests of the architecture: layering, declared dependencies, plug-ins, generated docs."""
