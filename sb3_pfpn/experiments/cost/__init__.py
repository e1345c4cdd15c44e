"""What a particle policy costs: training throughput against a Gaussian (:mod:`.throughput`),
scaling in particles and action dimensions (:mod:`.scaling`), DPG's update speed (:mod:`.dpg_updates`).
"""
