// windward as a Signal K server plugin: the estimator runs inside the server's process, through
// a Node native addon over windward's Rust core (windward.node, crates/windward-node), and
// publishes what `windward live` publishes: the same paths, metadata and statuses
// (docs/live.md). windward never commands the boat: it writes only its own paths.
'use strict'

const fs = require('fs')
const path = require('path')
const {
  HEADING_PATHS, DEFAULT_BRANCHES, SignalState, thrustersOf, sampleOf, deltaOf, antennaAdvice,
  antennaDue
} = require('./lib/live')

const METHODS = ['kalman', 'kalman-ned', 'baseline', 'baseline-gain-free', 'passive-observer',
  'disturbance-velocity']

module.exports = function (app) {
  const plugin = {
    id: 'windward',
    name: 'windward: where the weather comes from',
    description: 'Estimates the direction and size of the lumped weather force (wind, waves, ' +
      'current) from the helm and the boat\'s motion, with its uncertainty, and advises the ' +
      'heading with the bow into it'
  }
  let unsubscribes = []
  let timer = null

  plugin.schema = {
    type: 'object',
    required: ['vessel'],
    properties: {
      vessel: {
        type: 'string',
        title: 'Vessel file',
        description: 'The boat\'s model in windward\'s core form (JSON): write it with ' +
          '`windward vessels NAME_OR_TOML --core -o vessel.json`'
      },
      method: { type: 'string', title: 'Method', enum: METHODS, default: 'kalman' },
      otherMethods: {
        type: 'array',
        title: 'Further methods',
        description: 'Each published on its own branch, environment.windward.methods.<name>',
        items: { type: 'string', enum: METHODS },
        default: []
      },
      rateHz: { type: 'number', title: 'Publishing rate, Hz', minimum: 0.1, maximum: 50, default: 2 },
      publishAdvice: {
        type: 'boolean',
        title: 'Publish the advice',
        description: 'navigation.windward.bowIntoWeatherHeadingTrue and thrustSaving (advice only)',
        default: true
      },
      source: { type: 'string', title: 'Source label of the published data', default: 'windward' },
      weatherBranch: {
        type: 'string',
        title: 'Branch of the estimate\'s paths',
        description: 'weatherFromTrue, weatherFromSigma, weatherForce, status and methods.* go under it',
        default: 'environment.windward'
      },
      adviceBranch: {
        type: 'string',
        title: 'Branch of the advice\'s paths',
        description: 'bowIntoWeatherHeadingTrue and thrustSaving go under it',
        default: 'navigation.windward'
      }
    }
  }

  plugin.start = function (options) {
    let addon
    try {
      addon = require(path.join(__dirname, 'windward.node'))
    } catch (e) {
      app.setPluginError('windward.node is missing or does not load (' + e.message + '); ' +
        'build it: npm run build in the plugin folder (needs Rust: docs/live.md)')
      return
    }
    let vesselJson, vessel
    try {
      vesselJson = fs.readFileSync(options.vessel, 'utf8')
      vessel = JSON.parse(vesselJson)
    } catch (e) {
      app.setPluginError(`vessel: ${options.vessel}: ${e.message}; expected windward's core form ` +
        '(windward vessels NAME --core -o vessel.json)')
      return
    }
    const primary = options.method || 'kalman'
    const names = [primary, ...(options.otherMethods || []).filter((m) => m !== primary)]
    const estimators = {}
    try {
      for (const m of names) estimators[m] = new addon.Estimator(vesselJson, m)
    } catch (e) {
      app.setPluginError(e.message)
      return
    }
    const rateHz = options.rateHz || 2
    const advice = options.publishAdvice !== false
    const source = options.source || 'windward'
    const branch = (b) => /^[A-Za-z][A-Za-z0-9]*(\.[A-Za-z][A-Za-z0-9]*)*$/.test(b || '')
    for (const key of ['weatherBranch', 'adviceBranch']) {
      if (options[key] !== undefined && !branch(options[key])) {
        app.setPluginError(`${key}: ${JSON.stringify(options[key])} is not usable; expected a ` +
          'Signal K path such as environment.windward')
        return
      }
    }
    const branches = (options.weatherBranch || options.adviceBranch)
      ? {
          weather: options.weatherBranch || DEFAULT_BRANCHES.weather,
          advice: options.adviceBranch || DEFAULT_BRANCHES.advice
        }
      : DEFAULT_BRANCHES
    const thrusters = thrustersOf(vessel)
    const state = new SignalState()
    let firstStamp = NaN
    let last = null
    let lastDeltaMs = Date.now()
    let nextPublishMs = Date.now()
    let metaSent = false
    let published = 0

    function publish (nowMs) {
      if (last === null || nowMs < nextPublishMs) return
      // on the rate's grid, so that jitter in the data does not halve the rate
      nextPublishMs = Math.max(nextPublishMs + 1000 / rateHz, nowMs - 500 / rateHz)
      const e = last.ests[primary]
      const others = {}
      for (const m of names.slice(1)) others[m] = last.ests[m]
      app.handleMessage(plugin.id, deltaOf(e, last.stale, !metaSent, last.stamp, others,
        e.thrustSavingPct, source, advice, branches))
      metaSent = true
      published += 1
      if (published % 50 === 1) {
        app.setPluginStatus(`${primary}: ${last.stale ? 'stale' : e.statusName}`)
      }
    }

    // where the server's settings put the GNSS antenna, against the vessel file: one line in
    // the server's log, as windward live says it (live.js antennaDue: when both settings
    // have come, or at the first heading with what has)
    let antennaSaid = false

    function onDelta (delta) {
      const nowMs = Date.now()
      lastDeltaMs = nowMs
      const paths = state.apply(delta, nowMs)
      if (!antennaSaid && antennaDue(state.values, paths)) {
        antennaSaid = true
        const v = (p) => (state.values.get(p) || [undefined])[0]
        const line = antennaAdvice(v('sensors.gps.fromBow'), v('sensors.gps.fromCenter'),
          vessel.gnss_antenna_m)
        if (line !== null) app.error(line)
      }
      // one estimator step per heading update: the boat's own sample clock, on the data's time
      if (![...paths].some((p) => HEADING_PATHS.has(p))) return
      let stamp = state.headingStampS
      if (!Number.isFinite(stamp)) stamp = nowMs / 1000
      if (Number.isNaN(firstStamp)) firstStamp = stamp
      const tData = stamp - firstStamp
      const [sample, stale] = sampleOf(state, thrusters, tData, nowMs)
      const ests = {}
      for (const m of names) ests[m] = estimators[m].update(sample)
      last = { ests, stale, stamp }
      publish(nowMs)
    }

    app.subscriptionmanager.subscribe({
      context: 'vessels.self',
      subscribe: [
        { path: 'navigation.*', policy: 'instant' },
        { path: 'propulsion.*', policy: 'instant' },
        { path: 'steering.*', policy: 'instant' },
        { path: 'sensors.gps.*', policy: 'instant' }
      ]
    }, unsubscribes, (err) => app.error(err), onDelta)

    // no data: say so (stale) without feeding the estimator
    timer = setInterval(() => {
      const nowMs = Date.now()
      if (last !== null && nowMs - lastDeltaMs >= 1000 / rateHz) {
        last = Object.assign({}, last, { stale: true })
        publish(nowMs)
      }
    }, 1000 / rateHz)
    app.setPluginStatus(`estimating with ${names.join(', ')}`)
  }

  plugin.stop = function () {
    unsubscribes.forEach((f) => f())
    unsubscribes = []
    if (timer !== null) clearInterval(timer)
    timer = null
  }

  return plugin
}
