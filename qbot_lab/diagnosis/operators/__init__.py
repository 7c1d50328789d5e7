"""Transmissibility operators: the noncausal FIR operators fitted by least squares (:mod:`.fir`, paper (5.22)-(5.25)),
their rational (IIR) form (:mod:`.rational`), and the held predecessor speed that explains bursty message loss
(:mod:`.holds`). Each fits on runs and estimates one signal from others; they know nothing of classes."""
