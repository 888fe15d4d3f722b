/**:
  ros__parameters:
    vehicle:
      mass_kg: 20.0
