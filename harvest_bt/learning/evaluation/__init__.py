"""The paper's evaluation (Section IV-B/C; docs/design.md §9): :mod:`.evaluate` runs every method on
the same cases, :mod:`.tables` writes Tables I and II (Markdown, CSV, JSON, PNG), :mod:`.query_log`
records each policy query beside the scripted demonstrator's plan (``eval --queries``)."""
