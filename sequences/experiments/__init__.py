"""Experiments and their scoring: the paper's Section 6 as designs (:mod:`.designs`,
:mod:`.ablation`, :mod:`.shards`), the measures (:mod:`.evaluation`, :mod:`.scoring`,
:mod:`.shares`, :mod:`.recovery`, :mod:`.agreement`) and hidden state (:mod:`.hidden_state`).
Imports the cases, the store and the connectors."""
