// The REST side of the protocol for the page: fetch with the link's token, uploads with progress
// (XMLHttpRequest: fetch reports none), downloads as files, the session's photos (decoded once per
// session, editor.photos), and readable problem texts from RFC 7807 answers.

export class Rest {
  constructor(editor) {
    this.editor = editor;
  }

  /// fetch() with `Authorization: Bearer` when the page's link has a token.
  fetch(url, init = {}) {
    const headers = new Headers(init.headers ?? {});
    if (this.editor.token) headers.set('Authorization', `Bearer ${this.editor.token}`);
    return fetch(url, {...init, headers});
  }

  /// POSTs a file; `onProgress(fraction)` while it goes up. Resolves {status, body (parsed JSON
  /// or text)}; rejects when no answer came.
  upload(url, file, onProgress, headers = {}) {
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open('POST', url);
      if (this.editor.token) xhr.setRequestHeader('Authorization', `Bearer ${this.editor.token}`);
      for (const [k, v] of Object.entries(headers)) xhr.setRequestHeader(k, v);
      onProgress(0);
      xhr.upload.onprogress = (e) => {
        if (e.lengthComputable) onProgress(e.loaded / e.total);
      };
      xhr.onload = () => {
        let body = xhr.responseText;
        try {
          body = JSON.parse(body);
        } catch (e) {
          // not JSON
        }
        resolve({status: xhr.status, body});
      };
      xhr.onerror = () => reject(new Error('the upload failed: no answer from the server'));
      xhr.send(file);
    });
  }

  /// "detail (HTTP status)" of an upload's answer.
  static problemText(res) {
    const detail = typeof res.body === 'object' && res.body ? res.body.detail ?? res.body.title : String(res.body).slice(0, 200);
    return `${detail} (HTTP ${res.status})`;
  }

  /// Downloads `url` as a file named `filename`; a failure is toasted.
  async download(url, filename) {
    try {
      const res = await this.fetch(url);
      if (!res.ok) {
        const p = await res.json().catch(() => ({}));
        throw new Error(p.detail ?? `HTTP ${res.status}`);
      }
      const blob = await res.blob();
      const a = document.createElement('a');
      a.href = URL.createObjectURL(blob);
      a.download = filename;
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    } catch (e) {
      this.editor.toast(`Export failed: ${e.message}`);
    }
  }

  /// The session's image `asset` as an ImageBitmap, fetched and decoded once per session.
  photo(asset) {
    const e = this.editor;
    if (!e.photos.has(asset)) {
      const p = this.fetch(`/v1/sessions/${e.sessionId}/images/${asset}`)
          .then((res) => {
            if (!res.ok) throw new Error(`the photo could not be loaded (HTTP ${res.status})`);
            return res.blob();
          })
          .then((blob) => createImageBitmap(blob));
      const photos = e.photos;
      p.catch(() => photos.delete(asset));
      photos.set(asset, p);
    }
    return e.photos.get(asset);
  }
}
