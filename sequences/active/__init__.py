"""Mining, imitation and the active loop: problems of interest mined from a secondary case
base (:mod:`.mining`), imitation from a case base (:mod:`.imitation`), and a round of the
loop's domain parts (:mod:`.acquire`). The top of ``sequences``."""
