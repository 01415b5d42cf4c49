"""The paper's batch pipeline: explore, record runs, replay patterns, analyse, reproduce, report
and figures, and their `voxplore` sub-commands. It uses `exploration` and `analysis`, never the
service."""
