# Boeing 767-300 with two Pratt & Whitney PW4056 engines, clean configuration.
# Every number carries its provenance. "OpenAP" means the OpenAP 2.6 data files
# (openap/data/aircraft/b763.yml, openap/data/engine/engines.csv); "estimate" means
# an engineering estimate derived here, with its derivation.
id: b767-300
name: Boeing 767-300 / 2 x PW4056
mass_kg: 140000.0          # estimate: mid-weight between OEW 90,000 kg and MTOW 158,700 kg (OpenAP b763.yml)
wing_area_m2: 283.3        # OpenAP b763.yml wing.area
wing_span_m: 47.57         # OpenAP b763.yml wing.span
aerodynamics:
  cd0: 0.021               # OpenAP b763.yml drag.cd0 (OpenAP takes the B752 value)
  k_induced: 0.049         # OpenAP b763.yml drag.k (B752 value): C_D = cd0 + k C_L^2
  cl0: 0.20                # estimate: clean-wing zero-alpha lift of a cambered supercritical wing
  cl_alpha_per_rad: 4.7    # estimate: DATCOM lift slope, aspect ratio 7.99, half-chord sweep 28 deg, M = 0.4
  cl_max: 1.5              # estimate: clean-configuration maximum lift coefficient
engine:
  model: PW4056            # OpenAP b763.yml engine.options
  count: 2                 # OpenAP b763.yml engine.number
  max_thrust_n: 249100.0   # OpenAP engines.csv PW4056 max_thrust (static sea-level, per engine)
  bypass_ratio: 4.7        # OpenAP engines.csv PW4056 bpr
limits:
  alpha_min_deg: -5.0      # estimate: keeps C_L(alpha) >= cl0 - 0.41 away from negative stall
  alpha_max_deg: 12.0      # estimate: C_L(12 deg) = 1.18 < cl_max, a stall margin
  vmo_kt: 360.0            # OpenAP b763.yml vmo (calibrated airspeed)
  mmo: 0.86                # OpenAP b763.yml mmo
  ceiling_m: 13100.0       # OpenAP b763.yml ceiling
