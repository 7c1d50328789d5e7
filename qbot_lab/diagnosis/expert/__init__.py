"""The offline expert: hypotheses (a fault class at a site) with their operators, the residual classifier built on
them (:mod:`.classifier`: the paper's and the extended expert), the orders chosen by validation (:mod:`.selection`)
and the fitting and held-out scoring of both experts (:mod:`.fitting`)."""
