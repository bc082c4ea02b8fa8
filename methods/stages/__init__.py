"""The four stages of LLM-RG, one file each: (A) :mod:`~methods.stages.extract`, (B) :mod:`~methods.stages.detect`,
(C) :mod:`~methods.stages.caption`, (D) :mod:`~methods.stages.select`; :mod:`methods.stage_pipeline` overlaps them."""
