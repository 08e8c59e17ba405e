"""Cases and their files: what an agent perceives (:mod:`.scene`) on rcssserver's field
(:mod:`.field`), problems and sequences (:mod:`.problem`), cases and case bases
(:mod:`.case`), the JSON they are written in (:mod:`.scene_json`, :mod:`.seqfile`), the case
log of what experts answered (:mod:`.caselog`), and reading and writing files safely
(:mod:`.textfiles`, :mod:`.storage`). Imports nothing else of ``sequences``."""
