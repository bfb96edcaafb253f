// The track as a file: CSV in the columns of the server's pose CSV (service/ionet/pose_csv.py:
// what `ionet bridge` writes, and `ionet replay` after its recording column), or GeoJSON in
// the track's own metric frame.
"use strict";

const POSE_COLUMNS = "t,x,y,psi,attachment,moving,cxx,cxy,cyy,sigma_heading,world";

// `moving` as 1, or 0 while the motion detector held the phone; a pose without it: moving.
// The filter's columns (cov, sigma_heading, world: 1 after a fix) empty where a pose has none.
function trackCsv(poses) {
  const rows = poses.map((p) => [
    p.t, p.x, p.y, p.psi, p.attachment, p.moving === false ? 0 : 1,
    ...(p.cov || ["", "", ""]), p.sigma_heading ?? "",
    p.frame === undefined ? "" : p.frame === "world" ? 1 : 0,
  ]);
  return [POSE_COLUMNS, ...rows.map((r) => r.join(","))].join("\n") + "\n";
}

// GeoJSON positions are meant to be longitude, latitude; the service takes no geographic fix
// yet, so the coordinates are metres (from the start, or of the app's world frame once a fix
// came) and the `frame` property says so.
function trackGeoJson(poses, device) {
  return JSON.stringify({
    type: "FeatureCollection",
    features: [{
      type: "Feature",
      properties: {
        device_id: device,
        frame: poses.length && poses[poses.length - 1].frame === "world"
          ? "world metric: x, y in metres east and north of the fixes' origin, not longitude/latitude"
          : "local metric: x, y in metres from the start of the track, not longitude/latitude",
        units: "m",
        t: poses.map((p) => p.t),
      },
      geometry: { type: "LineString", coordinates: poses.map((p) => [p.x, p.y]) },
    }],
  }) + "\n";
}

function saveFile(name, type, text) {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  // Some browsers (Safari) read the blob after click() returns: free it later, not now.
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}
