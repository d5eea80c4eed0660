"""Authoring the course: the suites' catalogue (:mod:`.registry`), stubs and solved notebooks from
``solutions/`` (:mod:`.build`), the student bundle (:mod:`.bundle`) and the in-notebook ``check()``
(:mod:`.notebook`)."""
