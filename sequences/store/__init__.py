"""The store and the search: case bases as Arrow files (:mod:`.arrow`, :mod:`.schema`,
:mod:`.rows`), opened in either form (:mod:`.opening`); the search's fixed slots
(:mod:`.slots`), its index columns (:mod:`.index`) and the columns it reads (:mod:`.view`);
scene similarity (:mod:`.similarity`) and the nearest-case search (:mod:`.search`).
Imports only :mod:`sequences.cases`."""
