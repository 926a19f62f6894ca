// What the page knows between events (one object, shared by the modules).

export const state = {
  health: null,
  backend: null,
  docs: [],
  calibrations: [],
  activeCalibration: null,
  jobs: new Map(),        // job id -> {onMessage} for the jobs this page started
  buffered: new Map(),    // job id -> messages that came before we knew the id was ours
  lastMaps: null,
  lastRetrieved: [],
  lastCitedIds: new Set(),
  historyCurrent: null,
  profilePlot: null,
  heat: null,
  linkOpen: () => false,  // whether /ws is connected (set by main.mjs)
};
