apiVersion: v1
kind: Service
metadata:
  name: ionet
  namespace: ionet
  labels:
    app.kubernetes.io/name: ionet
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: ionet
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
