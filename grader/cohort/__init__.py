"""Grading a cohort: batches (:mod:`.batch`), the gradebook (:mod:`.gradebook`), reports (:mod:`.report`),
statistics (:mod:`.stats`), the progress bar (:mod:`.progress`), similarity (:mod:`.similarity`,
:mod:`.similarity_report`) and Gradescope (:mod:`.gradescope`, :mod:`.gradescope_run`)."""
