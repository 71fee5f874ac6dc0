"""The stack side of the papers' own plants (Zhu et al. 2002, Dhadekar & Talole 2018,
the adaptive robust FTC thesis, Nabil et al. 2013): controllers, FDD and
reconfiguration for the longitudinal aircraft (ndi_ude), the RLV attitude (dftc_attitude), the
UUV steering (uuv_ftc) and the twin-rotor MIMO system (trms_smc). Like every stage they see only
:class:`ftcstack.topics.PlantSample` and emit :class:`ftcstack.topics.PlantCommand`."""
