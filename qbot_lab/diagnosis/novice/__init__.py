"""The online novice: causal networks that imitate the expert's operators (:mod:`.causal`), trained as one batched
ensemble (:mod:`.networks`, torch), and the sample-by-sample classifier that runs them in numpy (:mod:`.online`)."""
