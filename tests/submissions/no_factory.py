"""Forgets the entry point: defines a filter but no make_estimator."""


def make_filter(context):
    return None
