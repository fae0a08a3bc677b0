//! The live GNSS parsers on arbitrary bytes, as a receiver's link may deliver them: NMEA 0183 (and
//! gpsd JSON) lines split anywhere, and MAVLink frames (the autopilot's GPS, a vehicle's mission
//! answers), unsigned and signed (a keyed reader checks MAVLink 2 signatures and replay); also the
//! mission file reader. Errors and skips are expected; panics are what is hunted.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use cellnav::flight::gnss_spec::GnssSpec;
    use cellnav::pipeline::gnss_in::{GnssConfig, GnssReader};
    let frame = geodesy::EnuFrame::new(geodesy::Geodetic {
        lat_deg: 52.0,
        lon_deg: 4.4,
        alt_m: 40.0,
    });
    let key = cellnav::flight::mavlink_sign::SigningKey::from_passphrase(b"fuzz passphrase");
    for (spec, key) in [
        (GnssSpec::Udp("127.0.0.1:1".into()), None),
        (GnssSpec::Gpsd("127.0.0.1:1".into()), None),
        (GnssSpec::MavlinkUdpIn("127.0.0.1:1".into()), None),
        (
            GnssSpec::MavlinkUdpIn("127.0.0.1:1".into()),
            Some(key.clone()),
        ),
    ] {
        let cfg = GnssConfig {
            spec,
            frame,
            start_day: Some(1_796_083_200),
            key,
        };
        if let Ok(mut r) = GnssReader::new(&cfg) {
            let cut = data.len() / 2;
            let _ = r.process(&data[..cut], 1.8e9);
            let _ = r.process(&data[cut..], 1.8e9);
            let _ = r.counts();
        }
    }
    // The input's frames signed with the key, so that the keyed reader gets past the signature check
    // into the timestamp rules and the decoder (random bytes alone almost never carry a valid one).
    let mut signer = cellnav::flight::mavlink_sign::Signer::new(key.clone(), 0);
    let mut framer = cellnav::flight::mavlink_in::Framer::new();
    let _ = framer.push(data, 1.8e9);
    let mut signed = Vec::new();
    for chunk in data.split(|&b| b == 0xFD) {
        let mut f = vec![0xFD];
        f.extend_from_slice(chunk);
        if let Some(s) = signer.sign(&f, 1.8e9) {
            signed.extend_from_slice(&s);
        }
    }
    let mut keyed = cellnav::flight::mavlink_in::Framer::with_key(key);
    let _ = keyed.push(&signed, 1.8e9);
    let _ = keyed.push(data, 1.8e9 - 120.0);
    let text = String::from_utf8_lossy(data);
    let _ = cellnav::flight::mission::from_plan("fuzz.plan", &text);
    let mut p = navigator::nmea::NmeaParser::new(None);
    for l in text.lines() {
        let _ = p.push_line(l);
    }
    let _ = navigator::nmea::first_rmc_day(&text);
});
