// What `windward live` does with Signal K data (python/windward/live.py), for the plugin that
// runs inside the server: the latest value of each path, the estimator's sample from them,
// and the delta that publishes an estimate. Kept rule for rule with live.py (the end-to-end
// test runs both on one replay and compares what they publish).
'use strict'

const HEADING_PATHS = new Set(['navigation.headingTrue', 'navigation.headingMagnetic'])
// windward/readers/geo.py
const EARTH_RADIUS_M = 6371000.0
const REST_SPEED_MPS = 0.05
const DEG = Math.PI / 180.0

const STATUS = ['converging', 'ok', 'unobservable', 'model-doubt']

const OUR_PATHS = {
  'environment.windward.weatherFromTrue': ['rad', 'Where the lumped weather force (wind, waves, current) comes from, true ' +
    'bearing; estimated by windward from the helm and motion, not measured. The force ' +
    'points the opposite way.'],
  'environment.windward.weatherFromSigma': ['rad', '1-sigma uncertainty of weatherFromTrue'],
  'environment.windward.weatherForce': ['N', 'Size of the lumped weather force (estimate)'],
  'environment.windward.status': [null, 'converging, ok, unobservable, model-doubt (the data contradict the boat\'s ' +
    'model), or stale inputs'],
  'navigation.windward.bowIntoWeatherHeadingTrue': ['rad', "Heading that puts the bow into the weather: where the vessel's model says the lumped force then comes from dead ahead (advice only: windward commands nothing)"],
  'navigation.windward.thrustSaving': ['ratio', 'Share of the summed thrust the vessel\'s model predicts turning the bow into ' +
    'the weather saves (advice only: windward commands nothing)']
}

const ADVICE_PATHS = new Set(['navigation.windward.bowIntoWeatherHeadingTrue', 'navigation.windward.thrustSaving'])

/** The latest value of each path and when it came (ms), and the data's own clock. */
class SignalState {
  constructor () {
    this.values = new Map()
    this.badMessages = 0
    this.origin = null
    this.headingStampS = NaN
  }

  /** Takes a delta (an object); returns the set of paths it updated. */
  apply (delta, nowMs) {
    const paths = new Set()
    try {
      if (typeof delta !== 'object' || delta === null) throw new TypeError('not an object')
      const updates = delta.updates || []
      if (!Array.isArray(updates)) throw new TypeError('updates is not a list')
      for (const up of updates) {
        const got = new Set()
        for (const pv of up.values || []) {
          const p = String(pv.path)
          this.values.set(p, [pv.value, nowMs])
          got.add(p)
        }
        if (up.timestamp && [...got].some((p) => HEADING_PATHS.has(p))) {
          this.headingStampS = Date.parse(up.timestamp) / 1000
        }
        for (const p of got) paths.add(p)
      }
    } catch (e) {
      this.badMessages += 1
      return new Set()
    }
    return paths
  }

  /** The latest value of a path, or null when it never came or is older than staleS. */
  get (path, nowMs, staleS) {
    const v = this.values.get(path)
    if (v === undefined || v[0] === null || v[0] === undefined || nowMs - v[1] > 1000 * staleS) return null
    return v[0]
  }
}

/** What each thruster's helm gives, from the vessel in the core's form. */
function thrustersOf (vessel) {
  return vessel.thrusters.map((t) => ({
    id: t.id,
    usesThrottle: t.map.kind === 'linear' || (t.map.kind === 'table' && t.map.input === 'throttle'),
    turns: t.mount.kind !== 'fixed'
  }))
}

/** The estimator's sample (the core's form) from the latest values, and whether a needed
 * signal is stale or missing (live.py's sample_of). */
function sampleOf (state, thrusters, tS, nowMs, staleS = 3.0) {
  const g = (p) => state.get(p, nowMs, staleS)
  let heading = g('navigation.headingTrue')
  if (heading === null && g('navigation.headingMagnetic') !== null) {
    heading = g('navigation.headingMagnetic') + (g('navigation.magneticVariation') || 0.0)
  }
  const pos = g('navigation.position')
  let north = NaN
  let east = NaN
  if (pos && typeof pos === 'object' && 'latitude' in pos && 'longitude' in pos) {
    if (state.origin === null) state.origin = [pos.latitude, pos.longitude]
    const [lat0, lon0] = state.origin
    north = ((pos.latitude - lat0) * DEG) * EARTH_RADIUS_M
    east = ((pos.longitude - lon0) * DEG) * EARTH_RADIUS_M * Math.cos(lat0 * DEG)
  }
  const sog = g('navigation.speedOverGround')
  const cog = g('navigation.courseOverGroundTrue')
  let u = NaN
  let v = NaN
  if (sog !== null && heading !== null) {
    let beta = (cog === null ? NaN : cog) - heading
    if (Number.isNaN(beta) && sog <= REST_SPEED_MPS) beta = 0.0
    u = sog * Math.cos(beta)
    v = sog * Math.sin(beta)
  }
  const r = g('navigation.rateOfTurn')
  const s = {
    timeS: tS,
    northM: north,
    eastM: east,
    headingRad: heading === null ? NaN : heading,
    uMps: u,
    vMps: v,
    rRadps: r === null ? NaN : r,
    throttle: [],
    gear: [],
    shaftRpm: [],
    angleRad: []
  }
  const rudder = g('steering.rudderAngle')
  // the motion from the velocity over ground, or from the fixes alone (a receiver that
  // sends no SOG: the Kalman filters learn the velocity from the fixes)
  let stale = heading === null || (Number.isNaN(u) && Number.isNaN(north))
  const gears = { Forward: 1.0, Neutral: 0.0, Reverse: -1.0 }
  for (const t of thrusters) {
    const base = `propulsion.${t.id}`
    const thr = g(`${base}.throttle`)
    const gear = g(`${base}.transmission.gear`)
    const rev = g(`${base}.revolutions`)
    let angle = g(`${base}.drive.thrustAngle`)
    angle = angle === null ? rudder : angle
    s.throttle.push(thr === null ? NaN : Number(thr))
    s.gear.push(gear === null || !(gear in gears) ? NaN : gears[gear])
    s.shaftRpm.push(rev === null ? NaN : 60.0 * Number(rev))
    s.angleRad.push(angle === null ? NaN : Number(angle))
    if (t.usesThrottle) {
      stale = stale || thr === null || gear === null
    } else {
      stale = stale || rev === null
    }
    if (t.turns) stale = stale || angle === null
  }
  return [s, stale]
}

/** A method's own branch: environment.windward.methods.passiveObserver. */
function methodPath (method) {
  const [head, ...rest] = method.split('-')
  return 'environment.windward.methods.' + head + rest.map((w) => w.charAt(0).toUpperCase() + w.slice(1)).join('')
}

function stamp (tS) {
  return new Date(tS * 1000).toISOString()
}

/** The default branches: where `windward live` publishes. */
const DEFAULT_BRANCHES = { weather: 'environment.windward', advice: 'navigation.windward' }

/** A path on the chosen branches (`environment.windward.x` -> `<weather>.x`). */
function onBranch (p, branches) {
  for (const [k, base] of Object.entries(DEFAULT_BRANCHES)) {
    if (p.startsWith(base + '.')) return branches[k] + p.slice(base.length)
  }
  return p
}

/** The delta that publishes an estimate (and the metadata, the first time): live.py's
 * delta_of, on the chosen branches (default: live's). `advice` false leaves out the advice. */
function deltaOf (est, stale, withMeta, stampS, others, savingPct, source, advice = true,
  branches = DEFAULT_BRANCHES) {
  const d = deltaOnLiveBranches(est, stale, withMeta, stampS, others, savingPct, source, advice)
  if (branches === DEFAULT_BRANCHES) return d
  for (const up of d.updates) {
    for (const v of up.values) v.path = onBranch(v.path, branches)
    for (const m of up.meta || []) m.path = onBranch(m.path, branches)
  }
  return d
}

function deltaOnLiveBranches (est, stale, withMeta, stampS, others, savingPct, source, advice) {
  const status = stale ? 'stale' : STATUS[est.status]
  const vals = []
  if (Number.isFinite(est.weatherFromRad)) {
    vals.push({ path: 'environment.windward.weatherFromTrue', value: est.weatherFromRad })
  }
  if (advice && Number.isFinite(est.suggestedHeadingRad) && !stale) {
    vals.push({ path: 'navigation.windward.bowIntoWeatherHeadingTrue', value: est.suggestedHeadingRad })
  }
  if (Number.isFinite(est.sigmaRad)) vals.push({ path: 'environment.windward.weatherFromSigma', value: est.sigmaRad })
  if (Number.isFinite(est.forceN)) vals.push({ path: 'environment.windward.weatherForce', value: est.forceN })
  if (advice && savingPct !== null && Number.isFinite(savingPct) && !stale) {
    vals.push({ path: 'navigation.windward.thrustSaving', value: savingPct / 100.0 })
  }
  vals.push({ path: 'environment.windward.status', value: status })
  for (const [m, e] of Object.entries(others || {})) {
    const base = methodPath(m)
    if (Number.isFinite(e.weatherFromRad)) vals.push({ path: `${base}.weatherFromTrue`, value: e.weatherFromRad })
    if (Number.isFinite(e.sigmaRad)) vals.push({ path: `${base}.weatherFromSigma`, value: e.sigmaRad })
    vals.push({ path: `${base}.status`, value: stale ? 'stale' : STATUS[e.status] })
  }
  const up = { $source: source, values: vals, timestamp: stamp(stampS === null ? Date.now() / 1000 : stampS) }
  if (withMeta) {
    const meta = {}
    for (const [p, d] of Object.entries(OUR_PATHS)) {
      if (advice || !ADVICE_PATHS.has(p)) meta[p] = d
    }
    for (const m of Object.keys(others || {})) {
      const base = methodPath(m)
      meta[`${base}.weatherFromTrue`] = ['rad', `Where the lumped weather force comes from, true, by the ${m} method ` +
        '(windward\'s estimate; the force points the opposite way)']
      meta[`${base}.weatherFromSigma`] = ['rad', `1-sigma uncertainty of the ${m} estimate`]
    }
    up.meta = Object.entries(meta).map(([p, [u, d]]) => ({ path: p, value: Object.assign({ description: d }, u ? { units: u } : {}) }))
  }
  return { context: 'vessels.self', updates: [up] }
}

// a difference across the beam beyond this, m, is worth a word (live.py's ANTENNA_TOLERANCE_M)
const ANTENNA_TOLERANCE_M = 0.5

function fmt (x) {
  // Python's '{:g}' for the few values said here
  return String(Number(x.toPrecision(6)))
}

// One line when the server knows where the GNSS antenna is (Signal K's sensors.gps.fromBow,
// and fromCenter, positive to port) and the vessel file does not agree; null otherwise.
// live.py's antenna_advice, word for word: only advice, nothing is taken over (the server
// measures from the bow, the vessel file from the body origin, which the server does not know).
function antennaAdvice (fromBow, fromCenter, antennaM) {
  const num = (x) => (typeof x === 'number' && Number.isFinite(x)) ? x : null
  fromBow = num(fromBow)
  fromCenter = num(fromCenter)
  if (fromBow === null && fromCenter === null) return null
  const [x, y] = antennaM || [0, 0]
  const parts = []
  if (fromBow !== null) parts.push(`${fmt(fromBow)} m from the bow`)
  if (fromCenter !== null) {
    parts.push(fromCenter
      ? `${fmt(Math.abs(fromCenter))} m to ${fromCenter > 0 ? 'port' : 'starboard'}`
      : 'on the centre line')
  }
  const place = parts.join(', ')
  const told = `[${fmt(x)}, ${fmt(y)}]`
  if (x === 0 && y === 0) {
    if (!fromCenter && fromBow === null) return null
    return `the server puts the GNSS antenna ${place}; the vessel's gnss_antenna_m is ` +
      `${told} (at the body origin): measure the antenna from the origin and set ` +
      'it, or the boat\'s turns read as motion (docs/vessels.md)'
  }
  if (fromCenter !== null && Math.abs(-fromCenter - y) > ANTENNA_TOLERANCE_M) {
    return `the server puts the GNSS antenna ${place}; the vessel's gnss_antenna_m is ` +
      `${told}, ${Math.abs(-fromCenter - y).toFixed(1)} m across the beam from it: check ` +
      'which is right (y is to starboard, Signal K\'s fromCenter to port)'
  }
  return null
}

const ANTENNA_PATHS = ['sensors.gps.fromBow', 'sensors.gps.fromCenter']

// Whether to weigh the antenna now (live.py's antenna_due): both settings have come, or a
// heading comes and at least one has (the server sends its settings before the data).
function antennaDue (values, paths) {
  const known = ANTENNA_PATHS.filter((p) => values.has(p)).length
  return known === 2 || (known === 1 && [...paths].some((p) => HEADING_PATHS.has(p)))
}

module.exports = {
  HEADING_PATHS, OUR_PATHS, STATUS, DEFAULT_BRANCHES, SignalState, thrustersOf, sampleOf, deltaOf,
  methodPath, antennaAdvice, antennaDue
}
