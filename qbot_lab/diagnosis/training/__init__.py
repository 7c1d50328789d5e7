"""Training the novice: the settings (:mod:`.config`, the ``training/*.toml`` presets), DAgger round by round
(:mod:`.dagger`) on rollouts the expert labels (:mod:`.rollouts`), adding a class to a trained model
(:mod:`.add_class`) and two trainings scheduled side by side on the cores (:mod:`.side_by_side`)."""
