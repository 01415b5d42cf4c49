"""The sensorimotor loop of one exploration: the body contract, the one parameter set with its
defaults, the one builder (robot + parameters + controller kind + seed), the step loop and its
records. The service, the viewer and the batch pipeline all run explorations through it."""
