"""The stack side of the papers' own plants (issue 7, REFERENCE §000-§004): controllers, FDD and
reconfiguration for the longitudinal aircraft (ndi_ude), the RLV attitude (dftc_attitude), the
UUV steering (uuv_ftc) and the twin-rotor MIMO system (trms_smc). Like every stage they see only
:class:`ftcstack.topics.PlantSample` and emit :class:`ftcstack.topics.PlantCommand`."""
