// A named event with listeners, after the js-signals the three.js editor uses
// (editor.signals.objectSelected.add(fn) / .dispatch(object)): modules subscribe to what they show
// instead of being refreshed by hand. No DOM: runs in node too (tests/web_client).

export class Signal {
  constructor() {
    this.listeners = [];
  }

  /// Adds a listener (once: adding the same function again does nothing); returns it, for remove().
  add(fn) {
    if (typeof fn !== 'function') throw new TypeError('Signal.add: a listener is a function');
    if (!this.listeners.includes(fn)) this.listeners.push(fn);
    return fn;
  }

  remove(fn) {
    const i = this.listeners.indexOf(fn);
    if (i >= 0) this.listeners.splice(i, 1);
  }

  /// Calls every listener with the arguments, in the order they were added. A listener added or
  /// removed during a dispatch takes effect from the next one. A listener that throws stops the
  /// dispatch and the error reaches the dispatcher (as with js-signals): listeners do not throw.
  dispatch(...args) {
    for (const fn of this.listeners.slice()) fn(...args);
  }

  get size() {
    return this.listeners.length;
  }
}

/// An object of Signals, one per name: signalSet(['stateChanged']) -> {stateChanged: Signal}.
export function signalSet(names) {
  return Object.freeze(Object.fromEntries(names.map((n) => [n, new Signal()])));
}
