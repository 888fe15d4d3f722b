/**:
  ros__parameters:
    vehicle:
      mass_kg: 1.0e308
