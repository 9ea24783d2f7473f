"""Prefect flows and the ``rtiflow`` command line: the only package that joins the others."""
