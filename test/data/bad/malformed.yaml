name: x
mass_kg: [1.8,
