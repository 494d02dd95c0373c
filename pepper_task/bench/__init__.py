"""Benchmarks: ``pepper-task bench NAME``; each module prints a table and writes JSON."""
