"""Connectors and the world: stimuli as columns and matched (:mod:`.stimuli`), connecting
sequences (:mod:`.connection`, :mod:`.connectors`, the paper's Algorithm 1), the world
behind a problem (:mod:`.world`) and the run-in through it (:mod:`.runin`), what an expert is
shown on the field (:mod:`.shown`), and sequences built from episodes and connections
(:mod:`.build`). Imports :mod:`sequences.cases` and :mod:`sequences.store`."""
