"""Per sun-horizon transition: dp, hold error, blower duty and energy in the hour around it."""
import csv, math, sys
R = 6371000.0
def rows(path):
    with open(path) as f:
        r = csv.reader(f); h = next(r); ix = {k: i for i, k in enumerate(h)}
        for row in r:
            yield {k: float(row[ix[k]]) if row[ix[k]] not in ('', 'nan') else float('nan') for k in
                   ('time_s','altitude_m','dp_pa','sun_elevation_deg','blower_flow_kgs','blower_energy_kwh','target_altitude_m','helium_superheat_k','protection_code')}
def main(path, half=1800.0, settle=600.0):
    data = list(rows(path))
    # first time target reached: altitude within 50 m of target
    tgt = data[-1]['target_altitude_m']
    t_reach = next(d['time_s'] for d in data if abs(d['altitude_m'] - tgt) < 20)
    data = [d for d in data if d['time_s'] >= t_reach + settle]
    dip = math.degrees(math.acos(R / (R + tgt)))
    ev = []
    for a, b in zip(data, data[1:]):
        ea, eb = a['sun_elevation_deg'] + dip, b['sun_elevation_deg'] + dip
        if ea <= 0 < eb: ev.append(('sunrise', b['time_s']))
        if ea > 0 >= eb: ev.append(('sunset', b['time_s']))
    print(f"{path}: target {tgt:.0f} m, hold from {t_reach+settle:.0f} s, horizon dip {dip:.2f} deg")
    print("event    t_s      dp_min  dp_max  max|dp rate|Pa/s  hold_rms  hold_max  duty>0.01  E_Wh  Hold_rows")
    for name, t in ev:
        w = [d for d in data if t - half <= d['time_s'] <= t + half]
        if len(w) < 2 * half * 0.9: continue
        dps = [d['dp_pa'] for d in w]
        err = [d['altitude_m'] - tgt for d in w]
        rate = max(abs(b['dp_pa'] - a['dp_pa']) / (b['time_s'] - a['time_s']) for a, b in zip(w, w[1:]))
        duty = sum(abs(d['blower_flow_kgs']) > 0.01 for d in w) / len(w)
        e = (w[-1]['blower_energy_kwh'] - w[0]['blower_energy_kwh']) * 1000
        hold = sum(d['protection_code'] in (2.0, 3.0) for d in w)
        rms = math.sqrt(sum(x * x for x in err) / len(err))
        print(f"{name:8s} {t:8.0f} {min(dps):7.1f} {max(dps):7.1f} {rate:8.2f} {rms:9.2f} {max(abs(x) for x in err):8.2f} {duty:9.2f} {e:6.1f} {hold:5d}")
    dps = [d['dp_pa'] for d in data]; err = [d['altitude_m'] - tgt for d in data]
    print(f"whole hold: dp {min(dps):.1f}-{max(dps):.1f}, rms {math.sqrt(sum(x*x for x in err)/len(err)):.2f}, max {max(abs(x) for x in err):.2f}")
    # where is dp max
    dmax = max(data, key=lambda d: d['dp_pa'])
    print(f"dp max at t={dmax['time_s']:.0f} sun elev {dmax['sun_elevation_deg']:.1f}")
for p in sys.argv[1:]: main(p)
