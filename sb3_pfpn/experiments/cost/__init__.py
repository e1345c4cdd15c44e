"""What a particle policy costs: training throughput against a Gaussian (:mod:`.throughput`, pooled over
runs by ``pool``), scaling in particles and action dimensions (:mod:`.scaling`), where a step's time
goes (``profile_step``, ``profile_sac_actor``), DPG's update speed (:mod:`.dpg_updates`) and
its whole loop against MushroomRL (:mod:`.dpg_loop`). Each study runs as
``python -m sb3_pfpn.experiments.cost <study>`` (the list: ``python -m sb3_pfpn.experiments.cost --help``).
"""
