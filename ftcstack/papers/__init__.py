"""The papers' own plants, flown by their own stacks: ``stacks/`` (the stack side: controllers,
FDD and reconfiguration; they see only PlantSample topics) and ``runners/`` (the reproduction
scenarios, which wire a plant of ``vehicles/`` to a stack: the papers' part of the harness)."""
