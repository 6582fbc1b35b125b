# The report's extractor: the most highly weighted particle.
_target_: estimators.extraction.max_weight
name: max_weight
