"""Fault injection: every safety rule of issue 14, at node level where the rule is about a node."""
