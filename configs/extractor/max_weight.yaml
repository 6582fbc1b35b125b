# The report's extractor: the most highly weighted particle.
name: max_weight
